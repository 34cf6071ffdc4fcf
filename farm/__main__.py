import signal
import sys

from .cli import main

if __name__ == "__main__":
    code = main()
    # the command is over: a Ctrl-C or a GUI cancel arriving now, while the interpreter (and bpy) shut
    # down, must not turn a finished run into a death by SIGINT (exit -2)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    sys.exit(code)
