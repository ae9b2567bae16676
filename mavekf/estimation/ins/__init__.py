"""The full-state navigation filter (``[estimator] kind = "ins"``): model
(:mod:`.model`), filter machinery (:mod:`.filter`), fusion horizon
(:mod:`.delay_buffer`) and the estimator behind the common interface
(:mod:`.estimator`)."""
