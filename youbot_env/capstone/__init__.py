"""The capstone jobs: ``youbot run`` (``simulate``, ``report``), ``youbot check`` (``check_csv``), the CLI."""
