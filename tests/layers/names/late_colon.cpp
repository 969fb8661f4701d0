// Not compiled: the input of tests/test-names-check-refuses-a-late-colon, a
// name longer than a line whose first ": " comes past where Catch2 can wrap it.
TEST_CASE(
    "a name long enough to wrap on the console, with its first colon late in it, at the end: "
    "it would never finish printing",
    "[names]") {}
