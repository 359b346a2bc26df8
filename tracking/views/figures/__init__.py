"""The seeds' figures reproduced (000 Figs. 4-6, 001 Figs. 4.1-4.6, 002 Figs. 2-6) and the tracking figures;
:mod:`~tracking.views.figures.catalogue` lists them for ``vlp-track figures``."""
