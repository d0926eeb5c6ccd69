"""The C sources of the compiled path, package data (runtime/compiled.py reads
them through importlib.resources, so a wheel carries them): the propagate driver,
the inline fmin/fmax and roundings (cdci_round.h, shared with cdci_taylor.c),
the tape interpreter and the units' header; and the validated mode's
Taylor-model step (cdci_taylor.c, runtime/validated_tape.py). They are
compiled as they are, configured by headers of ``#define``s that each build
writes (docs/architecture.md, "The compile contract")."""
