"""Every matplotlib figure of the project (Z-width plane, boundary, Figs. 5 and 6, replay, predict).

The figures take plain records and import only the core of :mod:`wristsim`, so that any layer
may draw them."""
