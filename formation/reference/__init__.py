"""The pages generated from the code: the configuration reference and the catalogue of choices."""
