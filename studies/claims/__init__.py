"""The thesis's claims (lemmas, theorems, remarks) checked numerically: the framework with
the chapter 5 claims, then chapters 6, 7 and 8."""
