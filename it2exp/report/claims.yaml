# The claims of Sections 5.1-5.4, each with the test that decides it (it2exp/report/claims.py;
# the method: docs/report-paper.md, "Claims").
# vocabulary: what the tests' words mean, fixed from the wording before looking at any result;
# thresholds: the vocabulary a claim's test uses, under the name its page prints;
# measure (and argument): the function of claims.py that measures it.
vocabulary:
  SIMILAR: 1.5          # "similar": a ratio within this factor either way
  SIMILAR_PARTLY: 2.0   # ... `partly` within this
  NOTABLE: 1.5          # "notably larger": at least this many times the other value
  RETAIN: 1.5           # "retains performance": sum of IAE at most this times case 1's
  RETAIN_PARTLY: 2.0    # ... `partly` up to this
  MUCH_LESS: 0.8        # "much less effort": type-2 sum of IAU at most this times type-1's
  MAGNITUDE: 2.0        # magnitudes: ours/paper within [1/this, this]
  TRACK_TOL: 0.05       # "desired tracking": late max |e_i| at most this share of max |y_ref,i|
  TRACK_PARTLY: 0.20    # ... `partly` up to this
  LATE_WINDOW: 5.0      # the late window [s] (half the horizon when shorter)
  FIRST_SECOND: 1.0     # "the first second" [s]
  PARTLY_FRACTION: 0.5  # counts: `partly` if at least this share holds
claims:
  - id: c1-tracking
    section: '5.1'
    statement: the simulations show that the proposed method performs well and the nonlinear system achieves the desired
      tracking performance in presence of parameter uncertainties
    test: 'case 1, type-2: max |e_i| over the last 5 s (or half the horizon) relative to max |y_ref,i|, no diverged
      run; reproduced if <= 5 % for every output, partly if <= 20 %'
    thresholds:
      TRACK_TOL: TRACK_TOL
      TRACK_PARTLY: TRACK_PARTLY
      LATE_WINDOW_s: LATE_WINDOW
    measure: tracking_case1
  - id: c1-similar
    section: '5.1'
    statement: Comparing the type-1 controller of [24] with our proposed method, both controllers have similar performance
    test: 'case 1: IAE_i(type-1)/IAE_i(type-2) for every output; reproduced if within a factor 1.5 either way, partly
      if within 2'
    thresholds:
      SIMILAR: SIMILAR
      SIMILAR_PARTLY: SIMILAR_PARTLY
    measure: similar_case1
  - id: c1-effort-first-second
    section: '5.1'
    statement: as shown in Fig. 8, our control scheme needs less control effort in the first second of operation
    test: 'case 1: integral_0^1 |u_i| dt (commanded u); reproduced if type-2 < type-1 for every input, partly if only
      for the sum over inputs'
    thresholds:
      window_s: FIRST_SECOND
    measure: effort_first_second
  - id: c2-type2-retains
    section: '5.2'
    statement: the proposed IAIT2F controller still retain its control performance
    test: 'type-2: sum_i IAE_i in case 2 / in case 1, no diverged run; reproduced if <= 1.5, partly if <= 2'
    thresholds:
      RETAIN: RETAIN
      RETAIN_PARTLY: RETAIN_PARTLY
    measure: retains
    argument: 2
  - id: c2-type1-errors
    section: '5.2'
    statement: unpredicted tracking errors emerge in the type-1 control scheme of [24]
    test: 'case 2, type-1: (a) max_i IAE_i(type-1)/IAE_i(type-2) >= 1.5 and (b) max_i IAE_i(type-1, case 2)/IAE_i(type-1,
      case 1) >= 1.5; reproduced if both, partly if one'
    thresholds:
      NOTABLE: NOTABLE
    measure: type1_errors
    argument: 2
  - id: c2-effort
    section: '5.2'
    statement: Fig. 11 illustrates that the proposed type-2 method needs less control effort comparing with the type-1
      method of [24]
    test: 'case 2: IAU_i(type-2) < IAU_i(type-1); reproduced if for every input, partly if only for the sum'
    thresholds: {}
    measure: less_effort
    argument: 2
  - id: c3-type1-errors
    section: '5.3'
    statement: the type-1 method of [24] does not support the backlash-like hysteresis property of control input and
      it concludes to undesirable tracking errors
    test: 'case 3, type-1: (a) max_i IAE_i(type-1)/IAE_i(type-2) >= 1.5 and (b) max_i IAE_i(type-1, case 3)/IAE_i(type-1,
      case 1) >= 1.5; reproduced if both, partly if one'
    thresholds:
      NOTABLE: NOTABLE
    measure: type1_errors
    argument: 3
  - id: c3-type2-robust
    section: '5.3'
    statement: the proposed type-2 method is completely robust stable in presence of backlash-like nonlinearities
    test: 'case 3, type-2: no diverged run and sum_i IAE_i(case 3)/sum_i IAE_i(case 1) <= 1.5 -> reproduced; no diverged
      run only -> partly'
    thresholds:
      RETAIN: RETAIN
    measure: type2_robust_case3
  - id: c3-effort-much-less
    section: '5.3'
    statement: it can maintain system robust stability with much less control effort
    test: 'case 3: sum IAU(type-2)/sum IAU(type-1) <= 0.8 and IAU_i(type-2) < IAU_i(type-1) for every input -> reproduced;
      sum ratio < 1 -> partly'
    thresholds:
      MUCH_LESS: MUCH_LESS
    measure: much_less_effort_case3
  - id: t1-orderings
    section: '5.4'
    statement: Table 1 Quantitative comparisons of proposed IAT2F controller with the type-1 method of [24]
    test: 'the row ordering of Table 1: type-2 < type-1 in each of the 12 entries (3 cases x IAE_1, IAE_2, IAU_1,
      IAU_2); reproduced if 12/12, partly if >= 50 % (6/12)'
    thresholds:
      PARTLY_FRACTION: PARTLY_FRACTION
    measure: orderings
  - id: effort-every-case
    section: 5.1-5.4
    statement: our control scheme needs less control effort in the first second of operation [5.1] / the proposed
      type-2 method needs less control effort comparing with the type-1 method of [24] [5.2] / with much less control
      effort [5.3]
    test: sum_i IAU_i(type-2) < sum_i IAU_i(type-1) in each of cases 1-3; reproduced if 3/3, partly if >= 1
    thresholds: {}
    measure: effort_every_case
  - id: t1-magnitude-iae
    section: '5.4'
    statement: Table 1 Quantitative comparisons of proposed IAT2F controller with the type-1 method of [24]
    test: 'the published IAE values: our IAE_i / the paper''s, 12 entries; reproduced if every entry within a factor
      2, partly if >= 50 % of them (6/12)'
    thresholds:
      MAGNITUDE: MAGNITUDE
      PARTLY_FRACTION: PARTLY_FRACTION
    measure: magnitude
    argument: IAE
  - id: t1-magnitude-iau
    section: '5.4'
    statement: Table 1 Quantitative comparisons of proposed IAT2F controller with the type-1 method of [24]
    test: 'the published IAU values: our IAU_i / the paper''s, 12 entries; reproduced if every entry within a factor
      2, partly if >= 50 % of them (6/12)'
    thresholds:
      MAGNITUDE: MAGNITUDE
      PARTLY_FRACTION: PARTLY_FRACTION
    measure: magnitude
    argument: IAU
  - id: s54-type1-unstable
    section: '5.4'
    statement: the type-1 method of [24] cannot maintain its stability in case of input nonlinearities and time varying
      time-delays
    test: 'type-1 in cases 2 and 3: reproduced if runs diverge in both; partly if in one, or if none diverges but
      the late max |e| is >= 1.5 x type-2''s in both (degraded, bounded); else not'
    thresholds:
      NOTABLE: NOTABLE
      LATE_WINDOW_s: LATE_WINDOW
    measure: type1_unstable
  - id: s54-type2-robust
    section: '5.4'
    statement: the proposed type-2 controller is robust to time-delayed dynamic and input nonlinearities
    test: 'type-2 in cases 2 and 3: no diverged run and sum IAE <= 1.5 x case 1''s in both -> reproduced; no diverged
      run only -> partly'
    thresholds:
      RETAIN: RETAIN
    measure: type2_robust_delay_hyst
