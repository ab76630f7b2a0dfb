"""Monte Carlo studies: a spec of distributions, chunks run by the batch core (on Dask), a report."""
