"""Recordings in other tools' formats: Foxglove's well-known schemas (:mod:`.foxglove_mcap`)."""
