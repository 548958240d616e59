"""optim: NSGA-II over the admittance gains, bounded by passivity, with a durable ledger.

``space`` (the search box), ``problem`` and ``algorithm`` (pymoo problem and the modes),
``repair`` (passivity repair), ``protocol`` (the evaluator protocol, free of MuJoCo and Rerun),
``evaluator`` (the simulator's evaluator), ``ledger`` (SQLite), ``runner`` (ask and tell),
``session`` (one optimization), ``compare`` (the paper's protocol), ``report`` (tables and
figures), ``cli`` (the ``optimize`` and ``compare`` commands).
"""
