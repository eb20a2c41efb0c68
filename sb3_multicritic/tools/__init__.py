"""What the project's commands share and the library does not need: one-line errors (:mod:`.cli`), the CPU
settings of a training process (:mod:`.runtime`), the readers of what a training left on disk (:mod:`.run_folders`)
and the record of what a run trained with (:mod:`.provenance`)."""
