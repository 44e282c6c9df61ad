import sys

try:
    from tofnav_cli.cli.app import main
except KeyboardInterrupt:
    sys.stderr.write("tofnav: interrupted\n")
    raise SystemExit(130) from None

main()
