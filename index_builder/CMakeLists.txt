# Offline training and the index file arrive with issues 4 and 5.
