"""A resolution sweep spread over worker processes with concurrent.futures, checked
against eoshape.sweep: designs pickle, so any executor (joblib, Dask, Ray) works the same.

    python examples/python/parallel_sweep.py
"""

import concurrent.futures
import itertools

import eoshape


def one(job):
    resolution, lam = job
    d = eoshape.design("bump", resolution=resolution, lam=lam)
    return {"resolution": resolution, "lambda": lam, "rel_l2_error": d.rel_l2_error,
            "design": d}


def main():
    jobs = list(itertools.product(range(2, 13), [0.0, 1e-2]))
    with concurrent.futures.ProcessPoolExecutor(max_workers=2) as pool:
        rows = list(pool.map(one, jobs))
    reference = eoshape.sweep("bump", resolutions="2..12", lam=[0.0, 1e-2])
    by_key = {(r["resolution"], r["lambda"]): r["rel_l2_error"] for r in reference}
    for r in rows:
        assert r["rel_l2_error"] == by_key[(r["resolution"], r["lambda"])], r
    coarsest = min(r["resolution"] for r in rows if r["rel_l2_error"] <= 1e-2)
    print(f"{len(rows)} designs in worker processes agree with eoshape.sweep; "
          f"coarsest D with rel_l2_error <= 1e-2: {coarsest}")


if __name__ == "__main__":
    main()
