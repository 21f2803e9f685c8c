? complex
: value
{a: 1}: 2
