"""What both driving task families share: the Leaderboard 2.0 driving score and the Bench2Drive route table.

:mod:`.score` (the driving score and route-run aggregation) and :mod:`.routes` (the paper's 10 seen and 10
unseen Bench2Drive routes, training and test seeds) are pure Python; the embedded simulator
(:mod:`gabril_bench_tasks.driving.embedded`) and the CARLA adapter (:mod:`gabril_bench_tasks.carla`) both score
with them. Nothing here imports ``carla``, highway-env, torch or cv2.
"""
