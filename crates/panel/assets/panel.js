// The operator panel's script: polls the panel's state and the live frame, and sends the
// operator's words. Written for this project; no library. Every text from the bus is put
// in the page as text (textContent), never as markup.
'use strict';

const TOKEN_KEY = 'hrc-panel-token';
const POLL_MS = 500;

// The token comes in the address's fragment (never sent to a server, so not in logs or
// referrers); it is kept for this tab only and taken out of the address bar.
function takeToken() {
  const m = location.hash.match(/token=([A-Za-z0-9._-]+)/);
  if (m) {
    sessionStorage.setItem(TOKEN_KEY, m[1]);
    history.replaceState(null, '', location.pathname);
  }
  return sessionStorage.getItem(TOKEN_KEY);
}

let token = takeToken();
let shownFrame = null;
let frameUrl = null;
let frameBusy = false;
let pendingProposal = null;
let lastChanges = -1;

const $ = (id) => document.getElementById(id);

function headers(extra) {
  const h = Object.assign({}, extra || {});
  if (token) h['Authorization'] = 'Bearer ' + token;
  return h;
}

function needToken() {
  $('token-form').hidden = false;
  $('link').textContent = 'the token is missing or wrong';
  $('link').classList.add('lost');
}

async function say(text) {
  const body = { text: text };
  const words = text.trim().toLowerCase();
  if ((words === 'yes' || words === 'no') && pendingProposal) body.proposal_id = pendingProposal;
  try {
    const r = await fetch('/api/say', {
      method: 'POST',
      headers: headers({ 'Content-Type': 'application/json' }),
      body: JSON.stringify(body),
      cache: 'no-store',
    });
    if (r.status === 401) needToken();
  } catch (e) {
    $('link').textContent = 'cannot reach the panel';
    $('link').classList.add('lost');
  }
}

function setText(el, text) {
  if (el.textContent !== text) el.textContent = text;
}

function showDialog(lines) {
  const list = $('dialog');
  const items = [];
  for (const l of lines) {
    const li = document.createElement('li');
    if (l.robot) li.classList.add('robot');
    if (l.asks) li.classList.add('asks');
    const who = document.createElement('span');
    who.className = 'who';
    who.textContent = l.who + ':';
    const what = document.createElement('span');
    what.textContent = l.text;
    li.append(who, what);
    items.push(li);
  }
  const atEnd = list.scrollTop + list.clientHeight >= list.scrollHeight - 4;
  list.replaceChildren(...items);
  if (atEnd) list.scrollTop = list.scrollHeight;
}

function showNodes(nodes) {
  const rows = nodes.map((n) => {
    const tr = document.createElement('tr');
    const cells = [n.name, n.state, n.detail || '', n.age_s.toFixed(1) + ' s ago'];
    for (const c of cells) {
      const td = document.createElement('td');
      td.textContent = c;
      tr.append(td);
    }
    tr.children[1].className = 'state-' + n.state;
    return tr;
  });
  $('nodes').tBodies[0].replaceChildren(...rows);
}

function showProposal(p) {
  const box = $('proposal');
  pendingProposal = p && p.state === 'pending' ? p.id : null;
  $('yes').disabled = !pendingProposal;
  $('no').disabled = !pendingProposal;
  if (!p) {
    box.hidden = true;
    return;
  }
  box.hidden = false;
  box.classList.toggle('accepted', p.state === 'accepted');
  setText($('proposal-text'), p.text);
  const items = p.relaxed.map((l) => {
    const li = document.createElement('li');
    const unit = l.name === 'speed_scale' ? ' %' : ' cm';
    li.textContent = l.name.replace('clearance:', 'clearance to ').replaceAll('_', ' ') + ': ' +
      Math.round(l.nominal * 100) + unit + ' → ' + Math.round(l.value * 100) + unit;
    return li;
  });
  $('proposal-limits').replaceChildren(...items);
  const t = p.time_to_goal_s == null ? '' : ' It reaches the goal in ' + p.time_to_goal_s.toFixed(1) + ' s.';
  setText($('proposal-state'), (p.state === 'pending' ? 'Verified in the twin; the blue path in the view.' + t
    : 'Accepted: the robot follows the blue path.'));
}

function showState(s) {
  const d = s.decision;
  if (d) {
    setText($('job-name'), d.job ? 'job ' + d.job : 'no job');
    $('job-progress').max = Math.max(1, d.num_tasks);
    $('job-progress').value = d.tasks_done;
    setText($('job-count'), d.tasks_done + ' of ' + d.num_tasks + ' done' +
      (d.tasks_skipped ? ', ' + d.tasks_skipped + ' skipped' : ''));
    setText($('phase'), d.phase);
    setText($('detail'), d.detail);
  }
  showProposal(s.proposal);
  showNodes(s.nodes);
  if (s.changes !== lastChanges) {
    lastChanges = s.changes;
    showDialog(s.dialog);
  }
  const live = s.live;
  if (live.status !== 'running') {
    setText($('view-caption'), 'live view ' + live.status);
  } else if (live.frame == null) {
    setText($('view-caption'), 'live view: waiting for the robot\'s state');
  } else {
    setText($('view-caption'), 'live view: frame ' + live.frame + ', rendered in ' + live.render_ms + ' ms, ' +
      live.dropped + ' dropped');
    if (live.frame !== shownFrame) loadFrame(live.frame);
  }
}

async function loadFrame(seq) {
  if (frameBusy) return;
  frameBusy = true;
  try {
    const r = await fetch('/api/frame', { headers: headers(), cache: 'no-store' });
    if (r.status === 200) {
      const url = URL.createObjectURL(await r.blob());
      $('view').src = url;
      // One picture held per tab: the previous one is let go.
      if (frameUrl) URL.revokeObjectURL(frameUrl);
      frameUrl = url;
      shownFrame = Number(r.headers.get('x-frame-seq')) || seq;
    }
  } finally {
    frameBusy = false;
  }
}

async function poll() {
  try {
    const r = await fetch('/api/state', { headers: headers(), cache: 'no-store' });
    if (r.status === 401) {
      needToken();
    } else if (r.ok) {
      $('token-form').hidden = true;
      $('link').textContent = 'connected';
      $('link').classList.remove('lost');
      showState(await r.json());
    }
  } catch (e) {
    $('link').textContent = 'cannot reach the panel';
    $('link').classList.add('lost');
  }
  setTimeout(poll, POLL_MS);
}

document.addEventListener('DOMContentLoaded', () => {
  for (const b of document.querySelectorAll('button[data-say]')) {
    b.addEventListener('click', () => say(b.dataset.say));
  }
  $('say-form').addEventListener('submit', (e) => {
    e.preventDefault();
    const t = $('say-text').value.trim();
    if (t) say(t);
    $('say-text').value = '';
  });
  $('token-form').addEventListener('submit', (e) => {
    e.preventDefault();
    token = $('token-text').value.trim();
    sessionStorage.setItem(TOKEN_KEY, token);
    $('token-text').value = '';
  });
  poll();
});
