"""The wire protocol of a distributed run: the MessagePack codec and its drop-and-count policy
(:mod:`core.wire.codec`), the run's key expressions (:mod:`core.wire.keys`) and the messages
(:mod:`core.wire.messages`). Imports :mod:`core.model` only."""
