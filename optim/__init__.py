"""optim: NSGA-II over the admittance gains, bounded by passivity, with a durable ledger.

``space`` (the search box), ``problem`` and ``algorithm`` (pymoo problem and the modes),
``repair`` (passivity repair), ``optimizers`` (NSGA-II, random search, Optuna behind one
ask/tell interface), ``protocol`` (the evaluator protocol, free of MuJoCo and Rerun),
``evaluator`` (the simulator's evaluator), ``runner`` (ask and tell), ``pareto``, ``ledger``
(SQLite: every table and every SQL statement of the project), ``cli`` (``optimize``,
``compare``, ``table1-ci``). :mod:`optim.paper` runs the paper's protocol, :mod:`optim.scale`
sweeps at scale.
"""
