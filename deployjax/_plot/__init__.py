"""Figures: the report's Figure 7 panels of one deployment, Monte-Carlo histograms."""
