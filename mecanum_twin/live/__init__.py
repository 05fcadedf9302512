"""The live twin (docs/live.md): the twin kept in step with a robot's stream and its prediction ahead
(:mod:`.predict`), the detector of a robot leaving the twin (:mod:`.detect`)."""
