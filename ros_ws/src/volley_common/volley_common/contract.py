"""What every message contract of volley_common raises on input it cannot use."""


class ContractError(ValueError):
    """A message that breaks its contract; ``field`` names the offending key or field and
    ``problem`` says what is wrong with it (the node logs both and drops the message)."""

    def __init__(self, field: str, problem: str):
        super().__init__(f"{field}: {problem}")
        self.field = field
        self.problem = problem
