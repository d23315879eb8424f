"""`navfilter import`: external trial data -> a navfilter trial log (truth channel + device sentences)."""

from __future__ import annotations

from navfilter.cli_args import given, input_file, output_file


def add_commands(sub) -> None:
    p = sub.add_parser("import", help="turn external trial data into a navfilter trial log")
    kinds = p.add_subparsers(dest="import_command", required=True)
    q = kinds.add_parser("esso", help="FRT-DS-ESSO free-running model trial CSV (Osaka University, CC BY-NC-SA)")
    q.add_argument("csv", type=input_file, help="one trial CSV of the data set")
    q.add_argument("--out", type=output_file, required=True, help="trial MCAP")
    q.add_argument("--nmea-log", type=output_file, help="TAG-blocked NMEA 0183 text log")
    q.add_argument("--seed", type=int, help="seed of the device noise (default 0)")
    q.add_argument("--log", choices=["vbw", "vhw"], help="dual-axis (VBW, default) or single-axis (VHW) speed log")
    q.add_argument("--sensors", help="sensor TOML or name (default esso-model)")
    q.add_argument("--ship", help="ship TOML or name for the metadata (default esso-osaka-model)")


def cmd_import(args) -> int:
    from navfilter.adapters.esso import import_esso

    s = import_esso(args.csv, args.out, args.nmea_log,
                    **given(args, seed="seed", log="log", sensors="suite", ship="ship"))
    print(f"wrote {s.out_mcap}: {s.used} of {s.rows} rows ({s.skipped} without data skipped, {s.held} held), "
          f"{s.duration_s:.0f} s, {s.truth} truth states, {s.sentences} sentences, {s.log.upper()} log")
    return 0


HANDLERS = {"import": cmd_import}
