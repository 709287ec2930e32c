"""Shape planning: the problem, its formulation, the starts, the verdicts and the plan."""
