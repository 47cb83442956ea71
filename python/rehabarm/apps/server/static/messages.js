// The dashboard's wire schema, generated from rehabarm/apps/server/messages.py:
// do not edit; regenerate with
//   python -m rehabarm.apps.server.messages > python/rehabarm/apps/server/static/messages.js
"use strict";
const REHABARM_MESSAGES = {
  "hello": {
    "fields": [
      "type",
      "version",
      "device"
    ]
  },
  "frame": {
    "fields": [
      "type",
      "seq",
      "session_id",
      "round",
      "of",
      "phase",
      "state",
      "t_s",
      "tick_unix_s",
      "sent_unix_s",
      "sides"
    ],
    "nested": {
      "sides": {
        "kind": "each",
        "fields": [
          "x_mm",
          "y_mm",
          "speed_mm_s",
          "f_human_n",
          "f_rep_n",
          "k",
          "eta_per_m2",
          "inside",
          "target_mm"
        ],
        "keys": [
          "left",
          "right"
        ]
      }
    }
  },
  "profile": {
    "fields": [
      "type",
      "round",
      "side",
      "t_s",
      "speed_mm_s",
      "desired_mm_s"
    ]
  },
  "round": {
    "fields": [
      "index",
      "phase",
      "task",
      "level",
      "status",
      "started_s",
      "duration_s",
      "sides",
      "type"
    ],
    "nested": {
      "sides": {
        "kind": "each",
        "fields": [
          "k",
          "eta_per_m2",
          "desired",
          "measured",
          "mean_force_human_n",
          "deviation_m"
        ],
        "nested": {
          "desired": {
            "kind": "model",
            "fields": [
              "peak_speed_m_s",
              "smoothness",
              "duration_s"
            ]
          },
          "measured": {
            "kind": "model",
            "fields": [
              "peak_speed_m_s",
              "smoothness",
              "duration_s"
            ]
          }
        },
        "keys": [
          "left",
          "right"
        ]
      }
    }
  },
  "event": {
    "fields": [
      "time_s",
      "round",
      "kind",
      "cause",
      "values",
      "type"
    ]
  },
  "session": {
    "fields": [
      "type",
      "session_id",
      "status",
      "reason"
    ]
  },
  "workspace": {
    "fields": [
      "type",
      "subject_id",
      "left",
      "right"
    ],
    "nested": {
      "left": {
        "kind": "model",
        "fields": [
          "boundary_mm"
        ]
      },
      "right": {
        "kind": "model",
        "fields": [
          "boundary_mm"
        ]
      }
    }
  }
};

const REHABARM_PAYLOADS = {
  "Error": {
    "fields": [
      "detail"
    ]
  },
  "Health": {
    "fields": [
      "version",
      "device",
      "db",
      "session_running"
    ]
  },
  "SubjectIn": {
    "fields": [
      "pseudonym",
      "height_mm",
      "affected_side",
      "fm_ue",
      "rom"
    ],
    "optional": [
      "affected_side",
      "fm_ue",
      "rom"
    ]
  },
  "Subject": {
    "fields": [
      "id",
      "pseudonym",
      "height_mm",
      "affected_side",
      "fm_ue",
      "rom"
    ]
  },
  "WorkspaceOut": {
    "fields": [
      "left",
      "right",
      "targets_mm"
    ],
    "nested": {
      "left": {
        "kind": "model",
        "fields": [
          "boundary_mm",
          "area_mm2",
          "centroid_mm"
        ]
      },
      "right": {
        "kind": "model",
        "fields": [
          "boundary_mm",
          "area_mm2",
          "centroid_mm"
        ]
      }
    }
  },
  "ProtocolInfo": {
    "fields": [
      "name",
      "description",
      "phases"
    ]
  },
  "SessionStart": {
    "fields": [
      "subject_id",
      "protocol",
      "device"
    ],
    "optional": [
      "device"
    ]
  },
  "SessionStarted": {
    "fields": [
      "session_id"
    ]
  },
  "SessionSummary": {
    "fields": [
      "id",
      "subject",
      "protocol",
      "status",
      "reason",
      "rounds",
      "started_at",
      "finished_at"
    ]
  },
  "SessionDetail": {
    "fields": [
      "id",
      "subject",
      "protocol",
      "status",
      "reason",
      "started_at",
      "finished_at",
      "rounds",
      "events"
    ]
  },
  "CurrentSession": {
    "fields": [
      "running",
      "session_id",
      "round",
      "of",
      "phase",
      "state",
      "status"
    ]
  },
  "CommandResult": {
    "fields": [
      "ok",
      "state"
    ]
  },
  "RoundRow": {
    "fields": [
      "index",
      "phase",
      "task",
      "level",
      "status",
      "started_s",
      "duration_s",
      "sides"
    ],
    "nested": {
      "sides": {
        "kind": "each",
        "fields": [
          "k",
          "eta_per_m2",
          "desired",
          "measured",
          "mean_force_human_n",
          "deviation_m"
        ],
        "nested": {
          "desired": {
            "kind": "model",
            "fields": [
              "peak_speed_m_s",
              "smoothness",
              "duration_s"
            ]
          },
          "measured": {
            "kind": "model",
            "fields": [
              "peak_speed_m_s",
              "smoothness",
              "duration_s"
            ]
          }
        },
        "keys": [
          "left",
          "right"
        ]
      }
    }
  },
  "EventOut": {
    "fields": [
      "time_s",
      "round",
      "kind",
      "cause",
      "values"
    ]
  }
};

function rehabarmCheckFields(obj, spec, where) {
  if (obj === null || typeof obj !== "object" || Array.isArray(obj)) {
    throw new Error(`${where}: expected an object, got ${JSON.stringify(obj)}`);
  }
  const optional = spec.optional || [];
  for (const name of spec.fields) {
    if (!(name in obj) && !optional.includes(name)) {
      throw new Error(`${where}: missing field ${JSON.stringify(name)}`);
    }
  }
  for (const [name, sub] of Object.entries(spec.nested || {})) {
    const value = obj[name];
    if (value === null || value === undefined) continue;
    if (sub.kind === "model") {
      rehabarmCheckFields(value, sub, `${where}.${name}`);
      continue;
    }
    for (const key of sub.keys || []) {
      if (!(key in value)) throw new Error(`${where}.${name}: missing key ${JSON.stringify(key)}`);
    }
    for (const [key, item] of Object.entries(value)) {
      rehabarmCheckFields(item, sub, `${where}.${name}.${key}`);
    }
  }
}

/** Throws unless `msg` is a known WebSocket message with every field; returns it. */
function checkMessage(msg) {
  if (msg === null || typeof msg !== "object" || typeof msg.type !== "string") {
    throw new Error(`a message needs a "type": ${JSON.stringify(msg)}`);
  }
  const spec = REHABARM_MESSAGES[msg.type];
  if (spec === undefined) throw new Error(`unknown message type ${JSON.stringify(msg.type)}`);
  rehabarmCheckFields(msg, spec, msg.type);
  return msg;
}

/** Throws unless `obj` has every field of the REST payload `name`; returns it. */
function checkPayload(name, obj) {
  const spec = REHABARM_PAYLOADS[name];
  if (spec === undefined) throw new Error(`unknown payload ${JSON.stringify(name)}`);
  rehabarmCheckFields(obj, spec, name);
  return obj;
}

globalThis.REHABARM_MESSAGES = REHABARM_MESSAGES;
globalThis.REHABARM_PAYLOADS = REHABARM_PAYLOADS;
globalThis.checkMessage = checkMessage;
globalThis.checkPayload = checkPayload;
