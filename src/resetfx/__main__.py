"""python -m resetfx"""
import sys

try:
    # Ctrl-C while numpy/numba/scipy are still importing must end the same way as during a run:
    # one line and status 130, not a traceback (cli.main handles it once it is running)
    from resetfx.app.cli import main
except KeyboardInterrupt:
    print("resetfx: interrupted", file=sys.stderr)
    sys.exit(130)

sys.exit(main())
