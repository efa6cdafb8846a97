"""Reports: terminal tables, PNG figures, one offline HTML page."""
