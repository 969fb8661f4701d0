// The MTurk test double checked by a real client: AWS's own SDK for
// JavaScript (@aws-sdk/client-mturk, pinned in tests/package-lock.json) calls
// every operation the double implements against the fake_mturk binary
// (FAKE_MTURK_BIN) and checks each answer as the SDK parsed it: Dates for
// times, strings for amounts, pagination, the errors' names and messages,
// the SDK's own retries on throttling and on 5xx, a session token. If the SDK
// is happy, the double speaks the protocol as AWS does.
//
// Prints `ok - name` or `not ok - name: why` per check, then `N passed, M
// failed`; exits non-zero if anything failed or threw.
import { spawn } from 'node:child_process';
import { createInterface } from 'node:readline';
import {
  MTurkClient,
  ApproveAssignmentCommand,
  AssociateQualificationWithWorkerCommand,
  CreateHITCommand,
  CreateQualificationTypeCommand,
  CreateWorkerBlockCommand,
  DeleteHITCommand,
  DeleteWorkerBlockCommand,
  GetAccountBalanceCommand,
  GetAssignmentCommand,
  GetHITCommand,
  ListAssignmentsForHITCommand,
  ListBonusPaymentsCommand,
  ListHITsCommand,
  ListQualificationTypesCommand,
  ListWorkerBlocksCommand,
  NotifyWorkersCommand,
  RejectAssignmentCommand,
  SendBonusCommand,
  UpdateExpirationForHITCommand,
  paginateListHITs,
} from '@aws-sdk/client-mturk';

const accessKeyId = 'AKIDFAKEMTURK';
const secretAccessKey = 'fake/secret/for/tests';
let passed = 0;
let failed = 0;

function check(name, ok, why = '') {
  if (ok) {
    passed++;
    console.log(`ok - ${name}`);
  } else {
    failed++;
    console.log(`not ok - ${name}: ${why}`);
  }
}

// Runs a check that may throw: a throw is a failure with its message.
async function step(name, body) {
  try {
    const why = await body();
    check(name, !why, why);
  } catch (e) {
    check(name, false, `threw ${e?.name}: ${e?.message}`);
  }
}

// The error a call must end with, or a description of what came instead.
async function failure(promise) {
  try {
    const out = await promise;
    return { unexpected: `succeeded with ${JSON.stringify(out)}` };
  } catch (e) {
    return { error: e };
  }
}

function startFake() {
  const bin = process.env.FAKE_MTURK_BIN;
  if (!bin) throw new Error('FAKE_MTURK_BIN is not set');
  const child = spawn(bin, ['--port', '0'], { stdio: ['ignore', 'pipe', 'inherit'] });
  return new Promise((resolve, reject) => {
    const timer = setTimeout(() => reject(new Error('fake_mturk did not start in 10 s')), 10000);
    child.on('error', reject);
    child.on('exit', (code) => reject(new Error(`fake_mturk exited with ${code}`)));
    createInterface({ input: child.stdout }).once('line', (line) => {
      clearTimeout(timer);
      const m = /^fake-mturk listening on (http:\/\/127\.0\.0\.1:\d+)$/.exec(line);
      if (!m) reject(new Error(`unexpected first line: ${line}`));
      else resolve({ child, endpoint: m[1] });
    });
  });
}

function stopFake(child) {
  return new Promise((resolve) => {
    if (child.exitCode !== null) return resolve(child.exitCode);
    child.removeAllListeners('exit');
    child.on('exit', (code, signal) => resolve(code ?? signal));
    child.kill('SIGTERM');
  });
}

function clientFor(endpoint, credentials = { accessKeyId, secretAccessKey }) {
  return new MTurkClient({ region: 'us-east-1', endpoint, credentials });
}

const externalQuestion = (url, height) =>
  '<ExternalQuestion xmlns="http://mechanicalturk.amazonaws.com/AWSMechanicalTurkDataSchemas/' +
  `2006-07-14/ExternalQuestion.xsd"><ExternalURL>${url}</ExternalURL>` +
  `<FrameHeight>${height}</FrameHeight></ExternalQuestion>`;

function hitInput(extra = {}) {
  return {
    MaxAssignments: 2,
    LifetimeInSeconds: 3600,
    AssignmentDurationInSeconds: 1800,
    AutoApprovalDelayInSeconds: 259200,
    Reward: '1.50',
    Title: 'Fly a drone with the crowd',
    Description: 'Steer a simulated quadcopter together with other workers.',
    Keywords: 'drone, crowd, game',
    Question: externalQuestion('https://study.example.org/?study=1&amp;mode=mturk', 800),
    ...extra,
  };
}

const isDate = (d) => d instanceof Date && !Number.isNaN(d.getTime());

async function main() {
  const { child, endpoint } = await startFake();
  const control = async (path, body) => {
    const res = await fetch(endpoint + path, body === undefined ? {} : {
      method: 'POST',
      headers: { 'content-type': 'application/json' },
      body: JSON.stringify(body),
    });
    return { status: res.status, body: await res.json() };
  };
  const state = async () => (await control('/_fake/state')).body;

  try {
    const mturk = clientFor(endpoint);
    // What the SDK puts on the wire, after signing (printed once, for the record).
    let lastRequest;
    mturk.middlewareStack.add((next) => async (args) => {
      lastRequest = args.request;
      return next(args);
    }, { step: 'deserialize', name: 'recordRequest' });

    await step('GetAccountBalance: AvailableBalance and OnHoldBalance are strings', async () => {
      const out = await mturk.send(new GetAccountBalanceCommand({}));
      if (out.AvailableBalance !== '10000.00') return `AvailableBalance ${out.AvailableBalance}`;
      if (out.OnHoldBalance !== '0.00') return `OnHoldBalance ${out.OnHoldBalance}`;
      if (!out.$metadata.requestId) return 'no requestId in $metadata';
      if (out.$metadata.httpStatusCode !== 200) return `status ${out.$metadata.httpStatusCode}`;
      const auth = lastRequest.headers.authorization ?? '';
      const signed = /SignedHeaders=([^,]+)/.exec(auth)?.[1];
      console.log(`# @aws-sdk/client-mturk signs: ${signed}`);
      console.log(`# and sends unsigned: ${Object.keys(lastRequest.headers)
        .filter((h) => h !== 'authorization' && !signed.split(';').includes(h)).join(';')}`);
      if (!signed?.includes('host') || !signed.includes('x-amz-date')) return `signed ${signed}`;
    });

    // A qualification type to keep earlier participants out, found again by name.
    let typeId;
    await step('CreateQualificationType: the type with its CreationTime as a Date', async () => {
      const out = await mturk.send(new CreateQualificationTypeCommand({
        Name: 'crowddrone-sdk-check-participated',
        Description: 'Took part in an earlier CrowdDrone study',
        QualificationTypeStatus: 'Active',
        Keywords: 'crowddrone',
      }));
      typeId = out.QualificationType?.QualificationTypeId;
      if (!typeId) return 'no QualificationTypeId';
      if (!isDate(out.QualificationType.CreationTime)) return 'CreationTime is not a Date';
      if (out.QualificationType.IsRequestable !== false) return 'IsRequestable is not false';
    });
    await step('CreateQualificationType: a repeated name is a RequestError', async () => {
      const { error, unexpected } = await failure(mturk.send(new CreateQualificationTypeCommand({
        Name: 'crowddrone-sdk-check-participated', Description: 'again',
        QualificationTypeStatus: 'Active',
      })));
      if (unexpected) return unexpected;
      if (error.name !== 'RequestError') return `name ${error.name}`;
      if (!error.message.includes('You have already created a QualificationType with this name.')) {
        return `message ${error.message}`;
      }
    });
    await step('ListQualificationTypes: finds the type by name', async () => {
      const out = await mturk.send(new ListQualificationTypesCommand({
        MustBeRequestable: false, MustBeOwnedByCaller: true, Query: 'sdk-check-participated',
      }));
      if (out.NumResults !== 1) return `NumResults ${out.NumResults}`;
      if (out.QualificationTypes[0].QualificationTypeId !== typeId) return 'another type';
    });
    await step('AssociateQualificationWithWorker: the veteran is qualified', async () => {
      await mturk.send(new AssociateQualificationWithWorkerCommand({
        QualificationTypeId: typeId, WorkerId: 'AVETERAN', IntegerValue: 1, SendNotification: false,
      }));
      const s = await state();
      if (!s.QualifiedWorkers[typeId]?.includes('AVETERAN')) {
        return JSON.stringify(s.QualifiedWorkers);
      }
    });

    const requirements = [
      { QualificationTypeId: typeId, Comparator: 'DoesNotExist', ActionsGuarded: 'DiscoverPreviewAndAccept' },
      { QualificationTypeId: '000000000000000000L0', Comparator: 'GreaterThanOrEqualTo', IntegerValues: [95] },
      { QualificationTypeId: '00000000000000000071', Comparator: 'EqualTo', LocaleValues: [{ Country: 'US' }] },
    ];
    const hitIds = [];
    await step('CreateHIT: five HITs, times as Dates, the Reward a string, requirements kept', async () => {
      for (let i = 0; i < 5; i++) {
        const out = await mturk.send(new CreateHITCommand(hitInput({
          QualificationRequirements: requirements, UniqueRequestToken: `sdk-check-hit-${i}`,
        })));
        const h = out.HIT;
        hitIds.push(h.HITId);
        if (!isDate(h.CreationTime) || !isDate(h.Expiration)) return 'CreationTime/Expiration not Dates';
        if (Math.abs((h.Expiration - h.CreationTime) / 1000 - 3600) > 1) return 'Expiration != +1 h';
        if (h.Reward !== '1.50') return `Reward ${JSON.stringify(h.Reward)}`;
        if (h.HITStatus !== 'Assignable') return `HITStatus ${h.HITStatus}`;
        if (h.MaxAssignments !== 2 || h.NumberOfAssignmentsAvailable !== 2) return 'assignments';
        if (JSON.stringify(h.QualificationRequirements) !== JSON.stringify(requirements)) {
          return `QualificationRequirements ${JSON.stringify(h.QualificationRequirements)}`;
        }
      }
      const balance = (await mturk.send(new GetAccountBalanceCommand({}))).AvailableBalance;
      if (balance !== (10000 - 5 * 1.5 * 2 * 1.2).toFixed(2)) return `balance ${balance}`;
    });
    const [hit, hit2] = hitIds;
    await step('CreateHIT: a repeated UniqueRequestToken names the earlier HIT', async () => {
      const { error, unexpected } = await failure(mturk.send(new CreateHITCommand(hitInput({
        UniqueRequestToken: 'sdk-check-hit-0',
      }))));
      if (unexpected) return unexpected;
      if (error.name !== 'RequestError') return `name ${error.name}`;
      if (!error.message.includes(hit)) return `message ${error.message}`;
      if (error.TurkErrorCode !== 'AWS.MechanicalTurk.DuplicateRequest') return `TurkErrorCode ${error.TurkErrorCode}`;
    });
    await step('CreateHIT: a plain http ExternalURL is a RequestError', async () => {
      const { error, unexpected } = await failure(mturk.send(new CreateHITCommand(hitInput({
        Question: externalQuestion('http://study.example.org/', 800),
      }))));
      if (unexpected) return unexpected;
      if (error.name !== 'RequestError' || error.$fault !== 'client') return `${error.name} ${error.$fault}`;
      if (!error.message.includes('https://')) return `message ${error.message}`;
    });
    await step('CreateHIT: a missing Reward is a RequestError naming it', async () => {
      const input = hitInput();
      delete input.Reward;
      const { error, unexpected } = await failure(mturk.send(new CreateHITCommand(input)));
      if (unexpected) return unexpected;
      if (error.name !== 'RequestError' || !error.message.includes('Reward')) {
        return `${error.name}: ${error.message}`;
      }
    });

    await step('GetHIT: the HIT, and an unknown id is a RequestError with its metadata', async () => {
      const out = await mturk.send(new GetHITCommand({ HITId: hit }));
      if (out.HIT.HITId !== hit || !isDate(out.HIT.CreationTime)) return 'the HIT';
      const { error, unexpected } = await failure(mturk.send(new GetHITCommand({ HITId: 'NOSUCHHIT' })));
      if (unexpected) return unexpected;
      if (error.name !== 'RequestError') return `name ${error.name}`;
      if (!error.message.startsWith('Hit NOSUCHHIT does not exist.')) return `message ${error.message}`;
      // The SDK moves the body's "Message" into error.message (error.Message stays unset).
      if (error.Message !== undefined && error.Message !== error.message) return 'Message differs';
      if (error.TurkErrorCode !== 'AWS.MechanicalTurk.HITDoesNotExist') return `TurkErrorCode ${error.TurkErrorCode}`;
      if (error.$metadata.httpStatusCode !== 400 || !error.$metadata.requestId) return 'metadata';
      if (error.$metadata.attempts !== 1) return `attempts ${error.$metadata.attempts}`;
    });

    await step('ListHITs: MaxResults 2 over 5 HITs gives all 5 through NextToken', async () => {
      const seen = [];
      let NextToken;
      let pages = 0;
      do {
        const out = await mturk.send(new ListHITsCommand({ MaxResults: 2, NextToken }));
        pages++;
        if (out.NumResults !== out.HITs.length) return 'NumResults != HITs.length';
        seen.push(...out.HITs.map((h) => h.HITId));
        NextToken = out.NextToken;
      } while (NextToken && pages < 10);
      if (pages !== 3) return `${pages} pages`;
      if (JSON.stringify(seen.sort()) !== JSON.stringify([...hitIds].sort())) return `saw ${seen}`;
    });
    await step('ListHITs: the SDK\'s own paginator sees all 5', async () => {
      const seen = [];
      for await (const page of paginateListHITs({ client: mturk, pageSize: 2 }, {})) {
        seen.push(...page.HITs.map((h) => h.HITId));
      }
      if (seen.length !== 5) return `saw ${seen.length}`;
    });

    let a1;
    let a2;
    await step('the workers\' side: /_fake/accept honours DoesNotExist, /_fake/submit', async () => {
      const veteran = await control('/_fake/accept', { HITId: hit, WorkerId: 'AVETERAN' });
      if (veteran.status !== 400) return `the veteran was let in: ${JSON.stringify(veteran)}`;
      a1 = (await control('/_fake/accept', { HITId: hit, WorkerId: 'AWORKER1' })).body.AssignmentId;
      a2 = (await control('/_fake/accept', { HITId: hit, WorkerId: 'AWORKER2' })).body.AssignmentId;
      if (!a1 || !a2) return 'no assignment ids';
      const full = await control('/_fake/accept', { HITId: hit, WorkerId: 'AWORKER3' });
      if (full.status !== 400) return 'a third worker got into a HIT of two';
      const answer = '<QuestionFormAnswers><Answer><QuestionIdentifier>done</QuestionIdentifier>' +
        '<FreeText>yes</FreeText></Answer></QuestionFormAnswers>';
      if ((await control('/_fake/submit', { AssignmentId: a1, Answer: answer })).status !== 200) return 'submit';
    });

    await step('ListAssignmentsForHIT: the submitted assignment, with Dates; not the accepted one', async () => {
      const out = await mturk.send(new ListAssignmentsForHITCommand({ HITId: hit }));
      if (out.NumResults !== 1) return `NumResults ${out.NumResults}`;
      const a = out.Assignments[0];
      if (a.AssignmentId !== a1 || a.WorkerId !== 'AWORKER1' || a.HITId !== hit) return 'ids';
      if (a.AssignmentStatus !== 'Submitted') return `status ${a.AssignmentStatus}`;
      for (const t of ['AcceptTime', 'SubmitTime', 'AutoApprovalTime', 'Deadline']) {
        if (!isDate(a[t])) return `${t} is not a Date`;
      }
      if (!a.Answer.includes('<FreeText>yes</FreeText>')) return 'Answer';
      const approved = await mturk.send(new ListAssignmentsForHITCommand({
        HITId: hit, AssignmentStatuses: ['Approved'],
      }));
      if (approved.NumResults !== 0) return 'the Approved filter listed a Submitted one';
    });
    await step('GetAssignment: the assignment and its HIT', async () => {
      const out = await mturk.send(new GetAssignmentCommand({ AssignmentId: a1 }));
      if (out.Assignment.AssignmentId !== a1 || out.HIT.HITId !== hit) return 'ids';
    });
    await step('ApproveAssignment: approved once; again is a RequestError', async () => {
      await mturk.send(new ApproveAssignmentCommand({ AssignmentId: a1, RequesterFeedback: 'Thanks!' }));
      const { error, unexpected } = await failure(mturk.send(new ApproveAssignmentCommand({ AssignmentId: a1 })));
      if (unexpected) return unexpected;
      if (error.name !== 'RequestError' || !error.message.includes('status of: Submitted')) {
        return `${error.name}: ${error.message}`;
      }
      const out = await mturk.send(new GetAssignmentCommand({ AssignmentId: a1 }));
      if (out.Assignment.AssignmentStatus !== 'Approved' || !isDate(out.Assignment.ApprovalTime)) return 'not Approved';
      if (out.Assignment.RequesterFeedback !== 'Thanks!') return 'RequesterFeedback';
    });
    await step('RejectAssignment: the second worker rejected with feedback', async () => {
      await control('/_fake/submit', { AssignmentId: a2 });
      await mturk.send(new RejectAssignmentCommand({ AssignmentId: a2, RequesterFeedback: 'Never flew' }));
      const out = await mturk.send(new GetAssignmentCommand({ AssignmentId: a2 }));
      if (out.Assignment.AssignmentStatus !== 'Rejected' || !isDate(out.Assignment.RejectionTime)) return 'not Rejected';
    });

    const bonus = {
      WorkerId: 'AWORKER1', AssignmentId: undefined, BonusAmount: '0.75',
      Reason: 'Waiting pay for the lobby', UniqueRequestToken: 'sdk-check-bonus-1',
    };
    await step('SendBonus twice with one token: a RequestError naming the token, one bonus', async () => {
      bonus.AssignmentId = a1;
      const first = await mturk.send(new SendBonusCommand(bonus));
      const { error, unexpected } = await failure(mturk.send(new SendBonusCommand(bonus)));
      if (unexpected) return unexpected;
      if (error.name !== 'RequestError') return `name ${error.name}`;
      if (!error.message.includes('UniqueRequestToken')) return `message ${error.message}`;
      if (!error.message.includes(first.$metadata.requestId)) return 'the earlier request id is not in the message';
      const s = await state();
      if (s.Bonuses.length !== 1) return `${s.Bonuses.length} bonuses`;
      if (s.Bonuses[0].BonusAmount !== '0.75') return 'amount';
    });
    await step('ListBonusPayments: the one bonus, GrantTime a Date', async () => {
      for (const by of [{ HITId: hit }, { AssignmentId: a1 }]) {
        const out = await mturk.send(new ListBonusPaymentsCommand(by));
        if (out.NumResults !== 1) return `NumResults ${out.NumResults} by ${JSON.stringify(by)}`;
        const b = out.BonusPayments[0];
        if (b.BonusAmount !== '0.75' || b.WorkerId !== 'AWORKER1' || !isDate(b.GrantTime)) return JSON.stringify(b);
      }
    });

    await step('DeleteHIT: refused while Assignable', async () => {
      const { error, unexpected } = await failure(mturk.send(new DeleteHITCommand({ HITId: hit2 })));
      if (unexpected) return unexpected;
      if (!error.message.includes("This HIT is currently in the state 'Assignable'")) return error.message;
    });
    await step('UpdateExpirationForHIT: a Date in the past closes the HIT; DeleteHIT disposes of it', async () => {
      await mturk.send(new UpdateExpirationForHITCommand({ HITId: hit, ExpireAt: new Date(Date.now() - 60000) }));
      const out = await mturk.send(new GetHITCommand({ HITId: hit }));
      if (out.HIT.HITStatus !== 'Reviewable') return `HITStatus ${out.HIT.HITStatus}`;
      if (out.HIT.Expiration > new Date()) return 'Expiration in the future';
      await mturk.send(new DeleteHITCommand({ HITId: hit }));
      const gone = await mturk.send(new GetHITCommand({ HITId: hit }));
      if (gone.HIT.HITStatus !== 'Disposed') return `HITStatus ${gone.HIT.HITStatus}`;
      const list = await mturk.send(new ListHITsCommand({ MaxResults: 100 }));
      if (list.NumResults !== 4 || list.HITs.some((h) => h.HITId === hit)) return 'still listed';
    });

    await step('CreateWorkerBlock, ListWorkerBlocks, NotifyWorkers, DeleteWorkerBlock', async () => {
      await mturk.send(new CreateWorkerBlockCommand({ WorkerId: 'AWORKER2', Reason: 'Never flew' }));
      const blocks = await mturk.send(new ListWorkerBlocksCommand({}));
      if (blocks.NumResults !== 1 || blocks.WorkerBlocks[0].WorkerId !== 'AWORKER2' ||
          blocks.WorkerBlocks[0].Reason !== 'Never flew') return JSON.stringify(blocks.WorkerBlocks);
      const out = await mturk.send(new NotifyWorkersCommand({
        Subject: 'We fly again', MessageText: 'Tomorrow at 10:00 UTC', WorkerIds: ['AWORKER1', 'AWORKER2'],
      }));
      const f = out.NotifyWorkersFailureStatuses;
      if (f.length !== 1 || f[0].WorkerId !== 'AWORKER2' || f[0].NotifyWorkersFailureCode !== 'HardFailure') {
        return JSON.stringify(f);
      }
      const s = await state();
      if (s.Notifications.length !== 1 || s.Notifications[0].WorkerIds.join() !== 'AWORKER1') {
        return JSON.stringify(s.Notifications);
      }
      await mturk.send(new DeleteWorkerBlockCommand({ WorkerId: 'AWORKER2', Reason: 'Appealed' }));
      if ((await mturk.send(new ListWorkerBlocksCommand({}))).NumResults !== 0) return 'still blocked';
    });

    await step('a wrong secret: InvalidSignatureException, the secret in no message, no retry', async () => {
      const before = (await state()).Calls.GetAccountBalance;
      const wrong = clientFor(endpoint, { accessKeyId, secretAccessKey: 'not/the/right/secret' });
      const { error, unexpected } = await failure(wrong.send(new GetAccountBalanceCommand({})));
      if (unexpected) return unexpected;
      if (error.name !== 'InvalidSignatureException') return `name ${error.name}`;
      if (!error.message.startsWith('The request signature we calculated does not match')) return error.message;
      if (JSON.stringify({ ...error, message: error.message }).includes(secretAccessKey)) return 'the secret leaked';
      if (error.$metadata.httpStatusCode !== 400) return `status ${error.$metadata.httpStatusCode}`;
      const s = await state();
      if (s.Calls.GetAccountBalance !== before + 1) return `${s.Calls.GetAccountBalance - before} attempts`;
      if (s.RefusedSignatures !== 1) return `RefusedSignatures ${s.RefusedSignatures}`;
    });
    await step('a wrong access key: UnrecognizedClientException', async () => {
      const wrong = clientFor(endpoint, { accessKeyId: 'AKIDSOMEBODYELSE', secretAccessKey });
      const { error, unexpected } = await failure(wrong.send(new GetAccountBalanceCommand({})));
      if (unexpected) return unexpected;
      if (error.name !== 'UnrecognizedClientException') return `name ${error.name}`;
      if (error.message !== 'The security token included in the request is invalid.') return error.message;
    });
    await step('a session token (temporary credentials) is accepted, and signed', async () => {
      const temporary = clientFor(endpoint, {
        accessKeyId, secretAccessKey, sessionToken: 'FwoGZXIvYXdzEFakeSessionTokenForTheDouble==',
      });
      temporary.middlewareStack.add((next) => async (args) => {
        lastRequest = args.request;
        return next(args);
      }, { step: 'deserialize', name: 'recordRequest' });
      const out = await temporary.send(new GetAccountBalanceCommand({}));
      if (!out.AvailableBalance) return 'no balance';
      if (!/SignedHeaders=[^,]*x-amz-security-token/.test(lastRequest.headers.authorization)) {
        return 'the token is not signed';
      }
    });

    await step('one ThrottlingException: the SDK retries by itself and succeeds (2 calls)', async () => {
      const before = (await state()).Calls.GetAccountBalance;
      await control('/_fake/fail', { Operation: 'GetAccountBalance', Times: 1, Type: 'ThrottlingException', Status: 400 });
      const out = await mturk.send(new GetAccountBalanceCommand({}));
      if (out.$metadata.attempts !== 2) return `attempts ${out.$metadata.attempts}`;
      const calls = (await state()).Calls.GetAccountBalance - before;
      if (calls !== 2) return `${calls} calls`;
    });
    await step('one 500 ServiceFault: the SDK retries by itself and succeeds (2 calls)', async () => {
      const before = (await state()).Calls.ListWorkerBlocks;
      await control('/_fake/fail', { Operation: 'ListWorkerBlocks', Times: 1, Type: 'ServiceFault', Status: 500 });
      const out = await mturk.send(new ListWorkerBlocksCommand({}));
      if (out.$metadata.attempts !== 2) return `attempts ${out.$metadata.attempts}`;
      const calls = (await state()).Calls.ListWorkerBlocks - before;
      if (calls !== 2) return `${calls} calls`;
    });
    await step('throttled past its attempts: the SDK gives up with ThrottlingException after 3', async () => {
      const before = (await state()).Calls.GetAccountBalance;
      await control('/_fake/fail', { Operation: 'GetAccountBalance', Times: 3, Type: 'ThrottlingException', Status: 400 });
      const { error, unexpected } = await failure(mturk.send(new GetAccountBalanceCommand({})));
      if (unexpected) return unexpected;
      if (error.name !== 'ThrottlingException' || error.message !== 'Rate exceeded') return `${error.name}: ${error.message}`;
      if (error.$metadata.attempts !== 3) return `attempts ${error.$metadata.attempts}`;
      const calls = (await state()).Calls.GetAccountBalance - before;
      if (calls !== 3) return `${calls} calls`;
    });
    await step('a RequestError is not retried', async () => {
      const before = (await state()).Calls.GetHIT;
      await failure(mturk.send(new GetHITCommand({ HITId: 'NOSUCHHIT' })));
      const calls = (await state()).Calls.GetHIT - before;
      if (calls !== 1) return `${calls} calls`;
    });
  } finally {
    const code = await stopFake(child);
    check('fake_mturk stops on SIGTERM with status 0', code === 0, `ended with ${code}`);
  }
}

try {
  await main();
} catch (e) {
  failed++;
  console.log(`not ok - the check itself: ${e?.stack ?? e}`);
}
console.log(`${passed} passed, ${failed} failed`);
process.exitCode = failed > 0 ? 1 : 0;
