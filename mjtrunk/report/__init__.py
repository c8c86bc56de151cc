"""Figures, tables and injury assessment of mjtrunk results.

One module per family of figures (``trajectory_figures``, ``activation_figures``,
``simulation_figures``) and ``injury`` for the L5/S1 load limits. Figure
functions take result objects and return a ``matplotlib.figure.Figure``; they
never call ``plt.show``.
"""
