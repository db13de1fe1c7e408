"""Solutions of the notebooks' exercises, for teachers (kept out of notebooks/ on purpose).

``tests/test_exercises_*.py`` import them (pytest puts tests/ on the path) and check that each
passes its check in ``zipdpl/exercises/``.
"""
