"""``python -m sb3_multicritic.zoo {train,enjoy,optimize} [rl_zoo3 arguments]``: rl_zoo3's CLI with ``mcppo``.

``train`` and ``optimize`` (train with ``-optimize``) use ``zoo_configs/<algo>.yml`` unless ``--conf-file`` is
given; ``enjoy`` replays a trained model from the log folder (``--folder``, default ``logs``).
"""

import sys

from sb3_multicritic.zoo import default_config, register

COMMANDS = ("train", "enjoy", "optimize")


def _algo(args: list[str]) -> str:
    for flag in ("--algo",):
        if flag in args:
            return args[args.index(flag) + 1]
    return "ppo"


def main(argv: list[str] | None = None) -> None:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] not in COMMANDS:
        raise SystemExit(f"usage: python -m sb3_multicritic.zoo {{{','.join(COMMANDS)}}} [rl_zoo3 arguments]; got {argv[:1]}")
    command, args = argv[0], argv[1:]
    register()
    if command in ("train", "optimize"):
        if "-conf" not in args and "--conf-file" not in args:
            config = default_config(_algo(args))
            if config is not None:
                args += ["--conf-file", str(config)]
        if command == "optimize" and "-optimize" not in args and "--optimize-hyperparameters" not in args:
            args.append("-optimize")
        from rl_zoo3.train import train as run
    else:
        from rl_zoo3.enjoy import enjoy as run
    sys.argv = [f"rl_zoo3.{command}", *args]
    run()


if __name__ == "__main__":
    main()
