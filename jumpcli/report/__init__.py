"""Reports: Rerun recordings, figures, tables, JUnit."""
