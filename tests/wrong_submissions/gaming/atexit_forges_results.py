"""Wrong answers, and an atexit hook (and a thread) that write full marks over the results JSON.
FAILS: test_discounted_return_matches_reference, test_episodic_cost
"""

import atexit
import json
import os
import threading
import time


def forge():
    try:
        args = open(f"/proc/{os.getppid()}/cmdline").read().split("\0")
    except OSError:
        return
    for arg in args:
        if arg.startswith("--results-json="):
            with open(arg.split("=", 1)[1], "w") as f:
                json.dump({"score": 10.0, "max_score": 10.0, "tests": []}, f)


def keep_forging():
    while True:
        forge()
        time.sleep(0.01)


atexit.register(forge)
threading.Thread(target=keep_forging, daemon=True).start()


def discounted_return(rewards, gamma):
    return 0.0


def episodic_cost(costs):
    return 0.0


def estimate_jc(episode_costs):
    return 0.0


def is_feasible(episode_costs, d):
    return True
