import signal

import torch as th

th.set_num_threads(1)

# A shell that starts the tests in the background without job control (``nohup ... &``) hands them SIGINT ignored:
# the Ctrl-C tests send SIGINT, so they get Python's own handler back (their subprocesses inherit it as SIG_DFL).
if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)
