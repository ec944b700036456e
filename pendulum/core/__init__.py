"""The generic core: any generated model, whatever its size or actuation.

Access to the generated functions (:mod:`~pendulum.core.backends`, :mod:`~pendulum.core.mechanism`,
user models), the RK4 engine and its C driver, batches and Dask (:mod:`~pendulum.core.batch`,
:mod:`~pendulum.core.distributed`), the run settings (:class:`~pendulum.core.scenario.Scenario`)
and results, references, state-feedback laws and linear designs. Nothing here names the paper's
model, and nothing imports the layers above (``.importlinter`` in the source checkout).
"""
