# A fresco shot on a render farm: one task per chunk of frames, each a
# `fresco render --frames A-B --warmup K --resume` whose images equal an
# uninterrupted render of the range where the warm-up covers the cache's reach
# (README, "Farm renders"). Open Job Description 2023-09 with TASK_CHUNKING:
# the farm cuts the frame range into contiguous chunks of ChunkSize frames;
# a last step merges the shot's summary.
#
#   openjd check farm/fresco.openjd.yaml
#   openjd run farm/fresco.openjd.yaml -p Shot=$PWD/fixtures/shots/helico.usda \
#     -p FirstFrame=1 -p LastFrame=24 -p ChunkSize=6 -p OutputPattern=$PWD/out/helico.####.exr
specificationVersion: 'jobtemplate-2023-09'
extensions:
  - TASK_CHUNKING
name: 'fresco {{RawParam.Shot}} {{Param.FirstFrame}}-{{Param.LastFrame}}'
parameterDefinitions:
  - name: Shot
    type: PATH
    objectType: FILE
    dataFlow: IN
    description: 'The USD stage (or scene JSON) to render.'
  - name: FirstFrame
    type: INT
    default: 1
  - name: LastFrame
    type: INT
    default: 24
  - name: ChunkSize
    type: INT
    default: 6
    minValue: 1
    description: 'Frames per task.'
  - name: Warmup
    type: INT
    default: 4
    minValue: 0
    description: >-
      Frames rendered (not written) before each chunk to prime the radiance
      cache; never before FirstFrame, which an uninterrupted render starts cold from.
  - name: Resolution
    type: STRING
    default: '640x360'
    minLength: 3
  - name: Mode
    type: STRING
    default: 'cached'
    allowedValues: ['cached', 'adaptive', 'mis']
  - name: OutputPattern
    type: PATH
    objectType: FILE
    dataFlow: OUT
    description: 'EXR per frame; #### or $F4 is the zero-padded frame number. A folder every worker sees.'
  - name: Aovs
    type: STRING
    default: 'all'
    minLength: 3
    description: "AOVs beside the beauty: all, none, or names such as Z,N,objectId (fresco render --aovs)."
  - name: ExrCompression
    type: STRING
    default: 'zip'
    allowedValues: ['zip', 'zips', 'rle', 'piz', 'none']
  - name: Threads
    type: INT
    default: 0
    minValue: 0
    description: 'Threads per render (0: all cores of the host).'
  - name: Fresco
    type: STRING
    default: 'fresco'
    description: 'The fresco binary on the workers (a name on PATH or an absolute path).'
steps:
  - name: Render
    parameterSpace:
      taskParameterDefinitions:
        - name: Frames
          type: CHUNK[INT]
          range: '{{Param.FirstFrame}}-{{Param.LastFrame}}'
          chunks:
            defaultTaskCount: '{{Param.ChunkSize}}'
            rangeConstraint: CONTIGUOUS
    script:
      actions:
        onRun:
          command: bash
          args: ['{{Task.File.RenderChunk}}']
      embeddedFiles:
        - name: RenderChunk
          type: TEXT
          data: |
            set -euo pipefail
            shopt -s extglob
            chunk='{{Task.Param.Frames}}'
            first="${chunk%%-*}"
            last="${chunk##*-}"
            # the warm-up stops at the range's first frame
            warmup=$(( first - {{Param.FirstFrame}} ))
            (( warmup > {{Param.Warmup}} )) && warmup={{Param.Warmup}}
            pattern='{{Param.OutputPattern}}'
            # each chunk's summary in NAME.chunks/ beside the frames, as `fresco farm` names them
            name="$(basename "$pattern")"
            base="${name%%[#\$]*}"
            base="${base%%+([._-])}"
            chunks="$(dirname "$pattern")/${base:-shot}.chunks"
            mkdir -p "$chunks"
            summary="$(printf '%s/%04d-%04d.summary.json' "$chunks" "$first" "$last")"
            threads=()
            (( {{Param.Threads}} > 0 )) && threads=(--threads {{Param.Threads}})
            echo "fresco: frames $first-$last, warm-up $warmup"
            exec '{{Param.Fresco}}' render '{{Param.Shot}}' \
              --frames "$first-$last" --warmup "$warmup" --resume --quiet \
              --res '{{Param.Resolution}}' --mode '{{Param.Mode}}' "${threads[@]}" \
              --aovs '{{Param.Aovs}}' --exr-compression '{{Param.ExrCompression}}' \
              -o "$pattern" --summary "$summary"
  - name: Summary
    # the shot's summary merged from the chunks', and every frame's stats,
    # once all of them are written (fresco farm --summarize renders nothing)
    dependencies:
      - dependsOn: Render
    script:
      actions:
        onRun:
          command: '{{Param.Fresco}}'
          args:
            - farm
            - '{{Param.Shot}}'
            - --summarize
            - --quiet
            - --frames
            - '{{Param.FirstFrame}}-{{Param.LastFrame}}'
            - --chunk
            - '{{Param.ChunkSize}}'
            - --warmup
            - '{{Param.Warmup}}'
            - --res
            - '{{Param.Resolution}}'
            - --mode
            - '{{Param.Mode}}'
            - -o
            - '{{Param.OutputPattern}}'
