"""Obstacles and contact: signed distances, gap minima, and the contact-adapted pieces."""
