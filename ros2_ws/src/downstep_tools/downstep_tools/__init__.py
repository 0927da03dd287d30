"""The tools around the graph: bags, analysis and summaries, the graph launcher."""
