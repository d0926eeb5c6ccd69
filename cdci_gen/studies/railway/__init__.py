"""The railway study of Goffaux, Remy & Vande Wouwer (2013), sections 4-5.

``track`` (the embedded track profile), ``simulate`` (the true trajectory and
the sensor log), ``study`` (Test 1, Test 2, the Monte Carlo and the summary)
and ``figures`` (the paper's Figs. 2-7 and a Monte Carlo histogram). The
command ``cdci-gen demo railway`` runs them end to end.
"""
