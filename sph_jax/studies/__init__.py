"""The studies layer: what is built on the jobs to validate, measure and calibrate.

``report`` / ``report_write`` (the seed thesis's validation chapter, both schemes), ``bench``
/ ``bench_pysph`` (time against error; PySPH beside us), ``stability`` (the stress map),
``calibration`` (optax calibration of the artificial viscosity).
"""
