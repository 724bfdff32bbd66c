"""The validation report (``dropswell report``): ``build`` runs what the report
needs and writes the page and its figures, ``claims`` holds the paper's
quantitative statements and checks each against the runs, ``records`` reads
the stored runs."""
