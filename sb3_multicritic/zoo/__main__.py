"""``python -m sb3_multicritic.zoo {train,enjoy,optimize} [rl_zoo3 arguments]``: rl_zoo3's CLI with ``mcppo``.

``train`` and ``optimize`` (train with ``-optimize``) use ``zoo_configs/<algo>.yml`` unless ``--conf-file`` is
given; ``enjoy`` replays a trained model from the log folder (``--folder``, default ``logs``). SIGTERM stops a
training as Ctrl-C does: rl_zoo3 saves the model trained so far.
"""

import sys

from sb3_multicritic.tools.cli import run_command, sigterm_as_ctrl_c
from sb3_multicritic.tools.runtime import keep_freed_memory
from sb3_multicritic.zoo import default_config, register, validate_config

COMMANDS = ("train", "enjoy", "optimize")


def _value(args: list[str], flags: tuple[str, ...], default: str | None) -> str | None:
    for flag in flags:
        if flag in args:
            return args[args.index(flag) + 1]
    return default


def main(argv: list[str] | None = None) -> None:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] not in COMMANDS:
        raise SystemExit(f"usage: python -m sb3_multicritic.zoo {{{','.join(COMMANDS)}}} [rl_zoo3 arguments]; got {argv[:1]}")
    command, args = argv[0], argv[1:]
    register()
    keep_freed_memory()  # rl_zoo3 sets the torch threads (--num-threads)
    if command in ("train", "optimize"):
        algo = _value(args, ("--algo",), "ppo")
        config = _value(args, ("-conf", "--conf-file"), None)
        if config is None and default_config(algo) is not None:
            config = str(default_config(algo))
            args += ["--conf-file", config]
        if config is not None:
            entries = validate_config(config, algo)
            env_id = _value(args, ("--env",), None)
            if env_id is not None and env_id not in entries:
                raise SystemExit(f"{config} has no entry for {env_id!r}; it has {sorted(entries)}")
        if command == "optimize" and "-optimize" not in args and "--optimize-hyperparameters" not in args:
            args.append("-optimize")
        from rl_zoo3.train import train as run
    else:
        from rl_zoo3.enjoy import enjoy as run
    sys.argv = [f"rl_zoo3.{command}", *args]
    with sigterm_as_ctrl_c():  # rl_zoo3 saves the model trained so far on Ctrl-C, and so on SIGTERM
        run()


if __name__ == "__main__":
    run_command(main)
