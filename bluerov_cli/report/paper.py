"""The paper's statements the report quotes (an OCR copy of its text, case names normalised)."""

PAPER = {
    "fig8": "As observed, the rapid-response approach leads to a faster system response; the "
            "orange line tends to lead the blue line in Figure 8. This effect is particularly "
            "pronounced in the heading angle response.",
    "sec62": "The study is performed on a model linearised at t = 450 s. The surge (x-dir) "
             "component is presented.",
    "Rise time": "Rise time decreases rapidly with increasing bandwidth but is not affected by "
                 "changes in phase margin.",
    "Settling time": "Settling time has a concave relationship (decreases then increases) with "
                     "increasing bandwidth and phase margin.",
    "Overshoot": "Overshoot is not affected by changes in bandwidth but decreases with "
                 "increasing phase margin.",
    "Gain margin": "Gain margin decreases with increasing values of bandwidth increasing but is "
                   "not affected by changes in phase margin.",
    "fig13_rise": "Rise time has an inverse quadratic coefficient of determination of 0.44 which "
                  "means it has a somewhat quadratic relationship with bandwidth.",
    "fig13_settling": "The quadratic coefficients of determination between setting time and "
                      "phase margin are 0.28 and 0.34 (inverse). This means a slight "
                      "correlation.",
    "fig13_overshoot": "Percentage overshoot has quadratic coefficients of determination of 0.48 "
                       "and 0.40 (inverse) with phase margin which means they are fairly "
                       "correlated.",
    "fig13_gm": "The quadratic coefficients of determination between gain margin and bandwidth "
                "are 0.66 and 0.64 (inverse) which indicates a relatively strong correlation.",
    "table6": "The observations are summarized in Table 6. '+' indicates improved performance, "
              "'-' indicates impaired performance and '0' indicates no clear trend.",
    "fig14": "In general, it is observed that the step responses are in general similar for the "
             "different cases except for the following cases:",
    "fig14_45": "Surge component in 1-45-0.1-fx-lv1 and 1-45-0.1-tn-lv1: The system is unstable "
                "under a current heading of 45 degree.",
    "fig14_rise": "Sway component in 1.5-30-0.1-fx-lv1: The rise time increases when the "
                  "balanced tuning approach is used.",
    "fig14_settling": "Sway component in 1-30-0.15-fx-lv1: The settling time becomes as large "
                      "as 60 seconds when the rapid-response tuning approach is used.",
    "fig16": "In general, actual time domain responses show larger differences between the "
             "different simulation cases compared to that observed from the step responses "
             "presented in Section 6.4.1. This means that it is important not to rely on the "
             "step responses purely and excessively when tuning is performed.",
    "fig16_rapid": "It is also observed that the rapid-response tuning approach produces a "
                   "somewhat poorer performance compared to the balanced tuning approach.",
    "fig19": "In general, it is observed that re-tuning the PID controllers leads to better "
             "performances.",
    "conclusion": "The results show that tuning a model solely using step responses from a "
                  "linearized model might not produce optimal results. Further it is important "
                  "to verify the system responses in time domain after tuning.",
    "conclusion_robust": "However, it is also shown that the base case controller gains are "
                         "sufficiently robust and lead to good performances for the other "
                         "simulation cases.",
}
"""The paper's statements the report quotes, by key."""

FIG13_OBSERVATIONS = (
    ("fig13_rise", (("Rise time", "Bandwidth"),)),
    ("fig13_settling", (("Phase margin", "Settling time"), ("Settling time", "Phase margin"))),
    ("fig13_overshoot", (("Phase margin", "Overshoot"), ("Overshoot", "Phase margin"))),
    ("fig13_gm", (("Bandwidth", "Gain margin"), ("Gain margin", "Bandwidth"))),
)
"""The determination coefficients each observation on Figure 13 is about (predictor, response)."""

PAPER_NUMBERS = {
    "fig14_settling_s": 60.0,  # PAPER["fig14_settling"]: "as large as 60 seconds"
}
"""Numbers the paper states in its text (not in ``paper_values.toml``), with their quote."""

PAPER_ITEMS = {"table6": "Table 6", "figure13": "Figure 13", "figures9_13": "Figures 9-13",
               "equation8": "eq. (8)", "no_trend": "0",
               "retuning": "Section 5"}
"""Names of the paper's tables, figures and equations (and Table 6's "no clear trend" symbol)
the templates use (``items`` in every template)."""
