"""The live engine: music features in, a 60 FPS pose stream out (docs/architecture.md).

The show pipeline, in the order the code runs it:

- audio thread, each hop (`runner.Engine._audio_step`): features and beat tracker
  (features/), beat/onset/level events, the music level (`guard.MusicLevel`), the
  motion clock advanced (`clock.BeatSync.advance`); when the display will soon leave the
  committed frames, the music window is handed to the model thread.
- model thread, each step (`runner.Engine._model_loop`):
  1. the controls applied (`Engine._apply_controls`: vigour, stride, style, re-seeds
     asked for, and the guard's due re-seed);
  2. the forecast side (`forecast.MotionState.predict`, then `.land`): the model step,
     then the corrections of `shaping`, in its order (check, seam and forecast
     smoothing, projection, placement, takeover, motion limit);
  3. the clock side's beat search (`clock.BeatSync.update_beats`) and the guard's watch
     (`guard.Reviver.update`); the stride tuner (`stride.StrideTuner`) times the step.
- tick thread, every 1/60 s (`runner.Engine.pose_now`): the clock side (look-ahead
  `BeatSync.ahead`, smoothed by `clock.DisplayClock`), the timeline read at that motion
  time, then the pose side (`filters.PoseFilters`: energy, stage leash, One Euro,
  freeze), then the outputs.

Where a new stage goes: a correction of each forecast in `shaping` (and its call in
`MotionState`), a reason to re-seed in `guard`, a change of timing in `clock`, a filter
of the shown pose in `filters`. `build.build_engine` is the one way to make an engine.
"""
