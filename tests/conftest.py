"""Session-wide set-up for the test suite."""

import signal

# The Ctrl-C tests (test_agent, test_bench, test_hostile, test_vector) stand for a user at a
# terminal, where SIGINT raises KeyboardInterrupt. A shell's background job (`make test &`,
# nohup) starts with SIGINT ignored, which every child process would inherit and no Ctrl-C
# would reach; restore the terminal's handler here. The children then start with the default
# disposition (a Python handler does not survive exec), as they would from a terminal.
if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)
