"""Output of a result: PNG figures, the offline HTML replay and the replay helpers they share."""
