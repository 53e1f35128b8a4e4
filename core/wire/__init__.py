"""The wire protocol of a distributed run: the MessagePack codec and its drop-and-count policy
(:mod:`core.wire.codec`), the run's key expressions (:mod:`core.wire.keys`) and the messages, one
struct each (:mod:`core.wire.messages`: the kinds and the typed reader; the structs in
:mod:`core.wire.world_msgs` and :mod:`core.wire.team_msgs`, their field types in
:mod:`core.wire.fields`). Imports :mod:`core.model` only."""
