"""Step adjustment: the next footprint and the time left in the step decided from the
measured DCM when the ankle alone cannot catch it (docs/stepping.md).

- :mod:`.settings`: the ``[stepping]`` table and its defaults;
- :mod:`.adapter`: the small QP over next footprint, tau = e^(w T) and DCM offset;
- :mod:`.replan`: the plan re-made from the adapted footprint and step time;
- :mod:`.stage`: the loop's stage that runs the adapter and swaps the plan.
"""
