"""The one error type for bad values handed to the simulated lab or the controller."""


class InvalidInput(ValueError):
    """A value was refused: non-finite, out of range, of the wrong length, or unreachable.

    The message names the value and says what was expected, so an API can pass it on as is.
    """

    def __init__(self, field: str, message: str):
        self.field = field
        super().__init__(f"{field}: {message}")


def finite_vector(field: str, values, length: int) -> tuple[float, ...]:
    """Return `values` as a tuple of `length` finite floats, or raise InvalidInput naming `field`."""
    try:
        items = list(values)
    except TypeError:
        raise InvalidInput(field, f"expected a list of {length} numbers") from None
    if len(items) != length:
        raise InvalidInput(field, f"expected {length} numbers, got {len(items)}")
    out = []
    for i, v in enumerate(items):
        if isinstance(v, bool):
            raise InvalidInput(f"{field}[{i}]", "expected a number, got a boolean")
        try:
            f = float(v)
        except (TypeError, ValueError):
            raise InvalidInput(f"{field}[{i}]", f"expected a number, got {type(v).__name__}") from None
        if f != f or f in (float("inf"), float("-inf")):
            raise InvalidInput(f"{field}[{i}]", "must be finite (not NaN or infinite)")
        out.append(f)
    return tuple(out)
