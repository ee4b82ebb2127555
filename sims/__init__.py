"""The world side of navstack: furnished rooms, physics, laser, mapping and scenarios."""
