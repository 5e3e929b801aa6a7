"""A syntax error: the grader must say so and give zero.
IMPORT_ERROR
"""

def discounted_return(rewards, gamma)
    return 0.0
