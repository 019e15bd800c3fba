"""Importers of recordings made by other tools: each reads one file into HSLOG logs in memory."""
