# A single string.

string data
